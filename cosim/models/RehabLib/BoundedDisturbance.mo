within RehabLib;
model BoundedDisturbance "Bounded uncertain torque D of study A, eq. 1 (zero by default)"
  parameter Real amplitude[5](each unit="N.m") = {0, 0, 0, 0, 0} "Amplitude of the sinusoidal disturbance (its bound)";
  parameter Real omega[5](each unit="rad/s") = {1, 1, 1, 1, 1} "Angular frequency of the disturbance";
  parameter Real phase[5](each unit="rad") = {0, 0, 0, 0, 0} "Phase of the disturbance";
  parameter Real offset[5](each unit="N.m") = {0, 0, 0, 0, 0} "Constant part of the disturbance";
  output Real tau[5](each unit="N.m") "Disturbance torque d_i, |d_i| <= |offset_i| + |amplitude_i|";
equation
  for i in 1:5 loop
    tau[i] = offset[i] + amplitude[i]*sin(omega[i]*time + phase[i]);
  end for;
end BoundedDisturbance;
