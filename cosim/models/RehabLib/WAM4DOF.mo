within RehabLib;
model WAM4DOF "Barrett WAM, 4-DOF configuration (study B): published DH table and link inertias"
  parameter Real tau_max[4](each unit="N.m") = {25, 20, 15, 15} "Joint torque limits (libbarrett)";
  parameter Real d_tool(unit="m") = 0.36 "Tool plate (force sensor) offset along z of frame 4";
  parameter Real v_smooth(unit="m/s") = 0.01 "Hand speed over which the rendered resistance fades in";
  input Real F_ext[3](each unit="N") "Force on the end effector (from the patient's hand), base frame";
  input Real f_res(unit="N") "Magnitude of the resistance rendered against the hand's motion (>= 0)";
  output Real p[3](each unit="m") "End-effector position, base frame";
  output Real v[3](each unit="m/s") "End-effector velocity, base frame";
  Real R0[5, 9](each unit="1") "Rotation of frame i-1 in the base frame, row-major (row 1: base)";
  Real o0[5, 3](each unit="m") "Origin of frame i-1, base frame";
  Real w0[5, 3](each unit="rad/s") "Angular velocity of frame i-1, base frame";
  Real vo[5, 3](each unit="m/s") "Velocity of the origin of frame i-1, base frame";
  Real ft[3](each unit="N") "Total force on the tool point (F_ext + F_res) in frame 4";
  Real F_res[3](each unit="N") "Rendered resistance on the end effector, base frame";
  Real speed_s(unit="m/s") "Smoothed hand speed sqrt(|v|^2 + v_smooth^2)";
  extends SerialChainBase(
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
equation
  R0[1, 1] = 1; R0[1, 2] = 0; R0[1, 3] = 0;
  R0[1, 4] = 0; R0[1, 5] = 1; R0[1, 6] = 0;
  R0[1, 7] = 0; R0[1, 8] = 0; R0[1, 9] = 1;
  for k in 1:3 loop
    o0[1, k] = 0;
    w0[1, k] = 0;
    vo[1, k] = 0;
  end for;
  for i in 1:4 loop
    // R0_i = R0_{i-1} A_i, A_i = [ct, -st ca, st sa; st, ct ca, -ct sa; 0, sa, ca]
    R0[i + 1, 1] = R0[i, 1]*ct[i] + R0[i, 2]*st[i];
    R0[i + 1, 2] = (-R0[i, 1]*st[i] + R0[i, 2]*ct[i])*cos(dh_alpha[i]) + R0[i, 3]*sin(dh_alpha[i]);
    R0[i + 1, 3] = (R0[i, 1]*st[i] - R0[i, 2]*ct[i])*sin(dh_alpha[i]) + R0[i, 3]*cos(dh_alpha[i]);
    R0[i + 1, 4] = R0[i, 4]*ct[i] + R0[i, 5]*st[i];
    R0[i + 1, 5] = (-R0[i, 4]*st[i] + R0[i, 5]*ct[i])*cos(dh_alpha[i]) + R0[i, 6]*sin(dh_alpha[i]);
    R0[i + 1, 6] = (R0[i, 4]*st[i] - R0[i, 5]*ct[i])*sin(dh_alpha[i]) + R0[i, 6]*cos(dh_alpha[i]);
    R0[i + 1, 7] = R0[i, 7]*ct[i] + R0[i, 8]*st[i];
    R0[i + 1, 8] = (-R0[i, 7]*st[i] + R0[i, 8]*ct[i])*cos(dh_alpha[i]) + R0[i, 9]*sin(dh_alpha[i]);
    R0[i + 1, 9] = (R0[i, 7]*st[i] - R0[i, 8]*ct[i])*sin(dh_alpha[i]) + R0[i, 9]*cos(dh_alpha[i]);
    // origin i = origin i-1 + R0_{i-1} (a ct, a st, d)
    o0[i + 1, 1] = o0[i, 1] + R0[i, 1]*dh_a[i]*ct[i] + R0[i, 2]*dh_a[i]*st[i] + R0[i, 3]*dh_d[i];
    o0[i + 1, 2] = o0[i, 2] + R0[i, 4]*dh_a[i]*ct[i] + R0[i, 5]*dh_a[i]*st[i] + R0[i, 6]*dh_d[i];
    o0[i + 1, 3] = o0[i, 3] + R0[i, 7]*dh_a[i]*ct[i] + R0[i, 8]*dh_a[i]*st[i] + R0[i, 9]*dh_d[i];
    // w_i = w_{i-1} + qd_i z_{i-1}, z_{i-1} the third column of R0_{i-1}
    w0[i + 1, 1] = w0[i, 1] + qd[i]*R0[i, 3];
    w0[i + 1, 2] = w0[i, 2] + qd[i]*R0[i, 6];
    w0[i + 1, 3] = w0[i, 3] + qd[i]*R0[i, 9];
    // v_i = v_{i-1} + w_i x (o_i - o_{i-1})
    vo[i + 1, 1] = vo[i, 1] + w0[i + 1, 2]*(o0[i + 1, 3] - o0[i, 3]) - w0[i + 1, 3]*(o0[i + 1, 2] - o0[i, 2]);
    vo[i + 1, 2] = vo[i, 2] + w0[i + 1, 3]*(o0[i + 1, 1] - o0[i, 1]) - w0[i + 1, 1]*(o0[i + 1, 3] - o0[i, 3]);
    vo[i + 1, 3] = vo[i, 3] + w0[i + 1, 1]*(o0[i + 1, 2] - o0[i, 2]) - w0[i + 1, 2]*(o0[i + 1, 1] - o0[i, 1]);
  end for;
  // Tool point: d_tool along z of frame 4.
  p[1] = o0[5, 1] + R0[5, 3]*d_tool;
  p[2] = o0[5, 2] + R0[5, 6]*d_tool;
  p[3] = o0[5, 3] + R0[5, 9]*d_tool;
  v[1] = vo[5, 1] + w0[5, 2]*(p[3] - o0[5, 3]) - w0[5, 3]*(p[2] - o0[5, 2]);
  v[2] = vo[5, 2] + w0[5, 3]*(p[1] - o0[5, 1]) - w0[5, 1]*(p[3] - o0[5, 3]);
  v[3] = vo[5, 3] + w0[5, 1]*(p[2] - o0[5, 2]) - w0[5, 2]*(p[1] - o0[5, 1]);
  // Resistance rendered by the servo loop: f_res against the hand's motion, smooth at rest.
  speed_s = sqrt(v[1]^2 + v[2]^2 + v[3]^2 + v_smooth^2);
  for k in 1:3 loop
    F_res[k] = -f_res*v[k]/speed_s;
  end for;
  // The hand's force and the resistance act on the tool point: link 4 exerts -(F_ext + F_res).
  ft[1] = R0[5, 1]*(F_ext[1] + F_res[1]) + R0[5, 4]*(F_ext[2] + F_res[2]) + R0[5, 7]*(F_ext[3] + F_res[3]);
  ft[2] = R0[5, 2]*(F_ext[1] + F_res[1]) + R0[5, 5]*(F_ext[2] + F_res[2]) + R0[5, 8]*(F_ext[3] + F_res[3]);
  ft[3] = R0[5, 3]*(F_ext[1] + F_res[1]) + R0[5, 6]*(F_ext[2] + F_res[2]) + R0[5, 9]*(F_ext[3] + F_res[3]);
  for k in 1:3 loop
    fc[4, k] = -ft[k];
  end for;
  // moment about origin 4 of -F_ext at (0, 0, d_tool): r x f
  nc[4, 1] = d_tool*ft[2];
  nc[4, 2] = -d_tool*ft[1];
  nc[4, 3] = 0;
  annotation(Documentation(info="<html>
<p>Joint-space dynamics of the 4-DOF Barrett WAM from the published libbarrett parameters
(shared/data/barrett_wam4.md: wam4.conf, inertial specifications Sept 2008): standard DH
with theta_i = q_i, link masses, centres of mass in the link frames and full inertia tensors
about the centres of mass. Base frame z axis up (gravity {0, 0, -9.81}). Joint ranges
J1 +-150 deg, J2 +-113 deg, J3 +-157 deg, J4 -50..180 deg; start at the home position
(0, -1.96, 0, 3.15) rad. The published home angle of J4, 3.15 rad, lies 0.008 rad beyond
the published 180 deg limit; both are kept as published.</p>
<p>The tool plate (force-sensor mount) sits d_tool = 0.36 m along z of frame 4. Outputs
the end-effector position <code>p</code> and velocity <code>v</code> in the base frame; the
force <code>F_ext</code> the patient's hand exerts on it (base frame) enters the dynamics
through the tip load of the Newton-Euler recursion, i.e. as J(q)' F_ext.</p>
<p>The resistance of study B is rendered here, as the WAM's servo loop would:
<code>F_res = -f_res v / sqrt(|v|^2 + v_smooth^2)</code> (against the motion, smooth through
rest) adds to the tip load. Inside the integrator the steep slope f_res/v_smooth at rest is
resolved by the error control; sampled by a co-simulation step it would be a stiff damper
that chatters unless the step is tiny. The controller sets only the magnitude
<code>f_res</code> (within the torque limits).</p>
</html>"));
end WAM4DOF;
