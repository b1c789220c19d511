package Oscillators "x'' = -x from x = 1, with and without events at its zero crossings"
  model Plain "No events: the integrator's own error"
    output Real x(start = 1, fixed = true) "Position";
    Real v(start = 0, fixed = true) "Velocity";
  equation
    der(x) = v;
    der(v) = -x;
  end Plain;
  model Crossing "An event at every zero crossing ((k - 1/2) pi), each one's time recorded"
    output Real x(start = 1, fixed = true) "Position";
    Real v(start = 0, fixed = true) "Velocity";
    output Real crossings(start = 0) "Number of zero crossings";
    output Real t_cross(start = -1) "Time of the last crossing";
  equation
    der(x) = v;
    der(v) = -x;
    when x < 0 then
      crossings = pre(crossings) + 1;
      t_cross = time;
    elsewhen x > 0 then
      crossings = pre(crossings) + 1;
      t_cross = time;
    end when;
  end Crossing;
end Oscillators;
