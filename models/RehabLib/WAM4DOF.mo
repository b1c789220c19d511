within RehabLib;
model WAM4DOF "Barrett WAM, 4-DOF configuration (study B): published DH table and link inertias"
  parameter Real tau_max[4](each unit="N.m") = {25, 20, 15, 15} "Joint torque limits (libbarrett)";
  extends SerialChain(
    n=4,
    dh_a={0, 0, 0.045, -0.045},
    dh_d={0, 0, 0.55, 0},
    dh_alpha={-1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 1.5707963267948966},
    dh_theta0={0, 0, 0, 0},
    m={10.7677, 3.8749, 1.8023, 1.0651},
    rc={{-4.43e-3, 121.89e-3, -0.66e-3}, {-2.37e-3, 31.06e-3, 15.42e-3},
        {-38.26e-3, 207.51e-3, 0.03e-3}, {10.95e-3, -0.03e-3, 140.54e-3}},
    Ixx={0.13488033, 0.02140958, 0.05911077, 0.01848577},
    Iyy={0.11328369, 0.01377875, 0.0032455, 0.01891658},
    Izz={0.0904633, 0.01558906, 0.05927043, 0.00197517},
    Ixy={-0.00213041, 0.00027172, -0.00249612, 0.00000219},
    Ixz={-0.00012485, 0.00002461, 0.00000738, -0.00160868},
    Iyz={0.00068555, -0.0018192, -0.00001767, 0.00000515},
    g={0, 0, -9.81},
    q_min={-2.618, -1.972, -2.740, -0.873},
    q_max={2.618, 1.972, 2.740, 3.142},
    q_start={0, -1.96, 0, 3.15});
  annotation(Documentation(info="<html>
<p>Joint-space dynamics of the 4-DOF Barrett WAM from the published libbarrett parameters
(shared/data/barrett_wam4.md: wam4.conf, inertial specifications Sept 2008): standard DH
with theta_i = q_i, link masses, centres of mass in the link frames and full inertia tensors
about the centres of mass. Base frame z axis up (gravity {0, 0, -9.81}). Joint ranges
J1 +-150 deg, J2 +-113 deg, J3 +-157 deg, J4 -50..180 deg; start at the home position
(0, -1.96, 0, 3.15) rad. The published home angle of J4, 3.15 rad, lies 0.008 rad beyond
the published 180 deg limit; both are kept as published.</p>
<p>Not yet modelled: the 0.36 m tool plate with the end-effector force input and the
end-effector position and velocity outputs (study B, part 1).</p>
</html>"));
end WAM4DOF;
