within RehabLib;
model PatientLimb5 "Patient arm strapped into the 5-DOF exoskeleton: torque it exerts on each joint"
  parameter Real k_passive[5](each unit="N.m/rad") = {0, 0, 0, 0, 0} "Passive joint stiffness of the human limb";
  parameter Real c_passive[5](each unit="N.m.s/rad") = {0, 0, 0, 0, 0} "Passive joint damping of the human limb";
  parameter Real q_rest[5](each unit="rad") = {0, 0, 0, 0, 0} "Rest posture of the passive impedance";
  input Real q[5](each unit="rad") "Joint angles of the exoskeleton";
  input Real qd[5](each unit="rad/s") "Joint velocities of the exoskeleton";
  output Real tau[5](each unit="N.m") "Torque the patient exerts on the exoskeleton joints";
  SpasmTorque spasm "Spasm torque B";
  BoundedDisturbance disturbance "Bounded disturbance D";
equation
  for i in 1:5 loop
    tau[i] = -(spasm.tau[i] + disturbance.tau[i]) - k_passive[i]*(q[i] - q_rest[i]) - c_passive[i]*qd[i];
  end for;
  annotation(Documentation(info="<html>
<p>Eq. 1 writes the spasm B and the disturbance D on the left-hand side,
<code>M q'' + C q' + G + D + B = u</code>, so the patient's torque on the arm is
<code>tau = -(B + D) - k_passive (q - q_rest) - c_passive q'</code>. With the passive impedance at
its default of zero, eq. 1 holds exactly.</p>
</html>"));
end PatientLimb5;
