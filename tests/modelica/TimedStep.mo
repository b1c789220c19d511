model TimedStep "A force switched on at a time and off when a position is reached"
  parameter Real t_on(unit = "s") = 1.5 "Switch-on time";
  parameter Real x_off(unit = "m") = 0.5 "Position at which the force switches off";
  output Real x(unit = "m", start = 0, fixed = true) "Position";
  Real f(unit = "m/s") "Drive";
  Real g "The same switch, literal (noEvent)";
equation
  f = if time >= t_on and x < x_off then 1 else 0;
  g = if noEvent(time >= t_on) then 1 else 0;
  der(x) = f;
end TimedStep;
