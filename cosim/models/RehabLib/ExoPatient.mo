within RehabLib;
model ExoPatient "Exoskeleton and patient limb composed: the monolithic plant of study A"
  input Real u[5](each unit="N.m") "Motor torques";
  output Real q[5](each unit="rad") "Joint angles";
  output Real qd[5](each unit="rad/s") "Joint velocities";
  Exoskeleton5DOF exo "Exoskeleton arm";
  PatientLimb5 patient "Patient limb";
equation
  for i in 1:5 loop
    exo.u[i] = u[i];
    exo.tau_ext[i] = patient.tau[i];
    patient.q[i] = exo.q[i];
    patient.qd[i] = exo.qd[i];
    q[i] = exo.q[i];
    qd[i] = exo.qd[i];
  end for;
end ExoPatient;
