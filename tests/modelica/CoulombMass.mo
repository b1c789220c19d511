model CoulombMass "A mass on a spring sliding with Coulomb friction until it sticks"
  parameter Real m(unit = "kg") = 1 "Mass";
  parameter Real k(unit = "N/m") = 1 "Spring stiffness";
  parameter Real F_c(unit = "N") = 0.12 "Coulomb friction force";
  output Real x(unit = "m", start = 1, fixed = true) "Position";
  output Real v(unit = "m/s", start = 0, fixed = true) "Velocity";
  output Real direction(start = -1) "Direction of sliding: 1, -1, or 0 when stuck";
  output Real reversals(start = 0) "Number of velocity reversals";
  output Real t_reversal(unit = "s", start = -1) "Time of the last reversal";
equation
  der(x) = v;
  m*der(v) = if direction == 0 then 0 else -k*x - direction*F_c;
  when direction > 0 and v < 0 or direction < 0 and v > 0 then
    direction = if abs(k*x) <= F_c then 0 else -pre(direction);
    reinit(v, 0);
    reversals = pre(reversals) + 1;
    t_reversal = time;
  end when;
end CoulombMass;
