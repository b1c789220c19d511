model DriftingSpring "Position fixed, velocity from an initial condition on the acceleration"
  parameter Real m(unit = "kg") = 1 "Mass";
  parameter Real k(unit = "N/m") = 4 "Stiffness";
  parameter Real c(unit = "N.s/m") = 0.5 "Damping";
  parameter Real F(unit = "N") = 2 "Constant force";
  output Real x(unit = "m", start = 0.1, fixed = true) "Position";
  output Real v(unit = "m/s", start = 0) "Velocity";
  output Real r(start = 1) "A root: r^3 + r = 10 at the start";
equation
  der(x) = v;
  m*der(v) = F - k*x - c*v;
  der(r) = 0;
initial equation
  der(v) = 0;
  r^3 + r = 10;
end DriftingSpring;
