model BouncingBall "The Modelica Reference-FMUs' BouncingBall, written in Modelica"
  parameter Real g(unit = "m/s2") = -9.81 "Gravity acting on the ball";
  parameter Real e = 0.7 "Coefficient of restitution";
  parameter Real v_min(unit = "m/s") = 0.1 "Bounce velocity below which the ball stays on the ground";
  output Real h(unit = "m", start = 1, fixed = true) "Position of the ball";
  output Real v(unit = "m/s", start = 0, fixed = true) "Velocity of the ball";
  output Real bounces(start = 0) "Number of bounces";
  output Real t_bounce(unit = "s", start = -1) "Time of the last bounce";
  discrete Real resting(start = 0) "1 once the ball lies on the ground";
equation
  der(h) = v;
  der(v) = if resting > 0.5 then 0 else g;
  when h < 0 then
    reinit(v, if -e*pre(v) < v_min then 0 else -e*pre(v));
    resting = if -e*pre(v) < v_min then 1 else 0;
    bounces = pre(bounces) + 1;
    t_bounce = time;
  end when;
end BouncingBall;
