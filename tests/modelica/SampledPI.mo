model SampledPI "A PI controller sampled every Ts around a first-order plant"
  parameter Real Ts(unit = "s") = 0.1 "Sample interval";
  parameter Real Kp = 2 "Proportional gain";
  parameter Real Ki(unit = "1/s") = 1 "Integral gain";
  parameter Real tau(unit = "s") = 0.5 "Plant time constant";
  parameter Real r = 1 "Set point";
  output Real y(start = 0, fixed = true) "Plant output";
  output Real u(start = 0) "Control, held between samples";
  discrete Real e(start = 0) "Sampled error";
  discrete Real I(start = 0) "Integral state";
equation
  tau*der(y) = -y + u;
  when sample(0, Ts) then
    e = r - y;
    I = pre(I) + Ki*Ts*e;
    u = Kp*e + I;
  end when;
end SampledPI;
