within RehabLib;
model SpasmTorque "Patient spasm torque B of study A, eq. 1: b_i = beta_i(t - T0) f_i(t)"
  parameter Real T0(unit="s") = 10 "Spasm onset time";
  parameter Real sigma[5](each unit="1/s") = {0.1, 0.1, 0.1, 0.1, 0.1} "Onset rate sigma_i (small: initial spasm, large: sudden spasm)";
  parameter Real amplitude[5](each unit="N.m") = {1, 0, 0, 0, 0} "Spasm amplitude f_i (constant, as in the paper's simulation)";
  output Real tau[5](each unit="N.m") "Spasm torque b_i";
  Real beta[5](each unit="1") "Onset profile beta_i(t - T0)";
equation
  for i in 1:5 loop
    beta[i] = if noEvent(time < T0) then 0 else 1 - exp(-sigma[i]*(time - T0));
    tau[i] = beta[i]*amplitude[i];
  end for;
  annotation(Documentation(info="<html>
<p>beta_i(t - T0) = 0 for t &lt; T0 and 1 - exp(-sigma_i (t - T0)) for t &gt;= T0. The paper
leaves f(t) general (the spasm's probability and size over the training time) and uses
f_1 = 1, f_2..f_5 = 0 with sigma_1 = 0.1 1/s in its simulation; here f_i is the constant
<code>amplitude[i]</code>. The default reproduces the paper's b_1 = 1 - exp(-(t - T0)/10).</p>
</html>"));
end SpasmTorque;
