within RehabLib;
partial model SerialChainBase "Serial chain of n revolute joints (standard DH), recursive Newton-Euler; the load at the tip is left to the extending class"
  parameter Integer n = 2 "Number of joints";
  parameter Real dh_a[n](each unit="m") = fill(0.0, n) "DH link length a_i (along x_i)";
  parameter Real dh_d[n](each unit="m") = fill(0.0, n) "DH link offset d_i (along z_{i-1})";
  parameter Real dh_alpha[n](each unit="rad") = fill(0.0, n) "DH link twist alpha_i (about x_i)";
  parameter Real dh_theta0[n](each unit="rad") = fill(0.0, n) "DH joint angle at q_i = 0";
  parameter Real m[n](each unit="kg") = fill(1.0, n) "Link masses";
  parameter Real rc[n, 3](each unit="m") = fill(0.0, n, 3) "Centre of mass of link i in frame i";
  parameter Real Ixx[n](each unit="kg.m2") = fill(0.01, n) "Inertia about the centre of mass, xx (frame i)";
  parameter Real Iyy[n](each unit="kg.m2") = fill(0.01, n) "Inertia about the centre of mass, yy (frame i)";
  parameter Real Izz[n](each unit="kg.m2") = fill(0.01, n) "Inertia about the centre of mass, zz (frame i)";
  parameter Real Ixy[n](each unit="kg.m2") = fill(0.0, n) "Inertia about the centre of mass, xy (frame i)";
  parameter Real Ixz[n](each unit="kg.m2") = fill(0.0, n) "Inertia about the centre of mass, xz (frame i)";
  parameter Real Iyz[n](each unit="kg.m2") = fill(0.0, n) "Inertia about the centre of mass, yz (frame i)";
  parameter Real b[n](each unit="N.m.s/rad") = fill(0.0, n) "Joint viscous friction";
  parameter Real J_drive[n](each unit="kg.m2") = fill(0.0, n) "Reflected rotor inertia of each joint drive (armature)";
  parameter Real g[3](each unit="m/s2") = {0.0, 0.0, -9.81} "Gravitational acceleration in the base frame";
  parameter Real q_min[n](each unit="rad") = fill(-3.14, n) "Lower joint limit (limit switch)";
  parameter Real q_max[n](each unit="rad") = fill(3.14, n) "Upper joint limit (limit switch)";
  parameter Real q_start[n](each unit="rad") = fill(0.0, n) "Initial joint angles";
  parameter Real qd_start[n](each unit="rad/s") = fill(0.0, n) "Initial joint velocities";
  input Real u[n](each unit="N.m") "Motor torques";
  input Real tau_ext[n](each unit="N.m") "External torques on the joints (from the patient)";
  output Real q[n](start=q_start, each fixed=true, each unit="rad") "Joint angles";
  output Real qd[n](start=qd_start, each fixed=true, each unit="rad/s") "Joint velocities";
  Real tau[n](each unit="N.m") "Inverse-dynamics torque M(q) q'' + C(q,q') q' + G(q)";
  Real ct[n](each unit="1") "cos(theta_i)";
  Real st[n](each unit="1") "sin(theta_i)";
  Real w[n + 1, 3](each unit="rad/s") "Angular velocity of frame i-1 (row 1: base), in its own frame";
  Real dw[n + 1, 3](each unit="rad/s2") "Angular acceleration of frame i-1, in its own frame";
  Real a[n + 1, 3](each unit="m/s2") "Acceleration of the origin of frame i-1 minus gravity, in its own frame";
  Real ac[n, 3](each unit="m/s2") "Acceleration of the centre of mass of link i minus gravity, frame i";
  Real f[n, 3](each unit="N") "Force on link i from link i-1, frame i";
  Real nm[n, 3](each unit="N.m") "Moment on link i from link i-1 about origin i-1, frame i";
  Real fc[n, 3](each unit="N") "Force link i exerts on link i+1 (row n: on the environment), frame i";
  Real nc[n, 3](each unit="N.m") "Moment link i exerts on link i+1 about origin i (row n: on the environment), frame i";
  Real wz[n, 3](each unit="rad/s") "Angular velocity of frame i-1 plus joint rate, frame i-1";
equation
  for i in 1:n loop
    der(q[i]) = qd[i];
    ct[i] = cos(q[i] + dh_theta0[i]);
    st[i] = sin(q[i] + dh_theta0[i]);
  end for;
  // Base: at rest, accelerating upwards at -g (gravity enters through the base acceleration).
  for k in 1:3 loop
    w[1, k] = 0;
    dw[1, k] = 0;
    a[1, k] = -g[k];
  end for;
  // Outward recursion. Rows i and i+1 hold frames i-1 and i; R = R_{i-1,i}, p = origin i in frame i.
  for i in 1:n loop
    wz[i, 1] = w[i, 1];
    wz[i, 2] = w[i, 2];
    wz[i, 3] = w[i, 3] + qd[i];
    // w_i = R' (w_{i-1} + qd_i z)
    w[i + 1, 1] = ct[i]*wz[i, 1] + st[i]*wz[i, 2];
    w[i + 1, 2] = cos(dh_alpha[i])*(-st[i]*wz[i, 1] + ct[i]*wz[i, 2]) + sin(dh_alpha[i])*wz[i, 3];
    w[i + 1, 3] = sin(dh_alpha[i])*(st[i]*wz[i, 1] - ct[i]*wz[i, 2]) + cos(dh_alpha[i])*wz[i, 3];
    // dw_i = R' (dw_{i-1} + qdd_i z + qd_i w_{i-1} x z), with w x z = (w2, -w1, 0)
    dw[i + 1, 1] = ct[i]*(dw[i, 1] + qd[i]*w[i, 2]) + st[i]*(dw[i, 2] - qd[i]*w[i, 1]);
    dw[i + 1, 2] = cos(dh_alpha[i])*(-st[i]*(dw[i, 1] + qd[i]*w[i, 2]) + ct[i]*(dw[i, 2] - qd[i]*w[i, 1]))
      + sin(dh_alpha[i])*(dw[i, 3] + der(qd[i]));
    dw[i + 1, 3] = sin(dh_alpha[i])*(st[i]*(dw[i, 1] + qd[i]*w[i, 2]) - ct[i]*(dw[i, 2] - qd[i]*w[i, 1]))
      + cos(dh_alpha[i])*(dw[i, 3] + der(qd[i]));
    // a_i = R' a_{i-1} + dw_i x p + w_i x (w_i x p), p = (a, d sin(alpha), d cos(alpha))
    a[i + 1, 1] = ct[i]*a[i, 1] + st[i]*a[i, 2]
      + dw[i + 1, 2]*dh_d[i]*cos(dh_alpha[i]) - dw[i + 1, 3]*dh_d[i]*sin(dh_alpha[i])
      + w[i + 1, 2]*(w[i + 1, 1]*dh_d[i]*sin(dh_alpha[i]) - w[i + 1, 2]*dh_a[i])
      - w[i + 1, 3]*(w[i + 1, 3]*dh_a[i] - w[i + 1, 1]*dh_d[i]*cos(dh_alpha[i]));
    a[i + 1, 2] = cos(dh_alpha[i])*(-st[i]*a[i, 1] + ct[i]*a[i, 2]) + sin(dh_alpha[i])*a[i, 3]
      + dw[i + 1, 3]*dh_a[i] - dw[i + 1, 1]*dh_d[i]*cos(dh_alpha[i])
      + w[i + 1, 3]*(w[i + 1, 2]*dh_d[i]*cos(dh_alpha[i]) - w[i + 1, 3]*dh_d[i]*sin(dh_alpha[i]))
      - w[i + 1, 1]*(w[i + 1, 1]*dh_d[i]*sin(dh_alpha[i]) - w[i + 1, 2]*dh_a[i]);
    a[i + 1, 3] = sin(dh_alpha[i])*(st[i]*a[i, 1] - ct[i]*a[i, 2]) + cos(dh_alpha[i])*a[i, 3]
      + dw[i + 1, 1]*dh_d[i]*sin(dh_alpha[i]) - dw[i + 1, 2]*dh_a[i]
      + w[i + 1, 1]*(w[i + 1, 3]*dh_a[i] - w[i + 1, 1]*dh_d[i]*cos(dh_alpha[i]))
      - w[i + 1, 2]*(w[i + 1, 2]*dh_d[i]*cos(dh_alpha[i]) - w[i + 1, 3]*dh_d[i]*sin(dh_alpha[i]));
    // ac_i = a_i + dw_i x rc + w_i x (w_i x rc)
    ac[i, 1] = a[i + 1, 1] + dw[i + 1, 2]*rc[i, 3] - dw[i + 1, 3]*rc[i, 2]
      + w[i + 1, 2]*(w[i + 1, 1]*rc[i, 2] - w[i + 1, 2]*rc[i, 1])
      - w[i + 1, 3]*(w[i + 1, 3]*rc[i, 1] - w[i + 1, 1]*rc[i, 3]);
    ac[i, 2] = a[i + 1, 2] + dw[i + 1, 3]*rc[i, 1] - dw[i + 1, 1]*rc[i, 3]
      + w[i + 1, 3]*(w[i + 1, 2]*rc[i, 3] - w[i + 1, 3]*rc[i, 2])
      - w[i + 1, 1]*(w[i + 1, 1]*rc[i, 2] - w[i + 1, 2]*rc[i, 1]);
    ac[i, 3] = a[i + 1, 3] + dw[i + 1, 1]*rc[i, 2] - dw[i + 1, 2]*rc[i, 1]
      + w[i + 1, 1]*(w[i + 1, 3]*rc[i, 1] - w[i + 1, 1]*rc[i, 3])
      - w[i + 1, 2]*(w[i + 1, 2]*rc[i, 3] - w[i + 1, 3]*rc[i, 2]);
  end for;
  // Inward recursion: the load from link i+1 rotated into frame i (R = R_{i,i+1}).
  for i in 1:n - 1 loop
    fc[i, 1] = ct[i + 1]*f[i + 1, 1] - st[i + 1]*(cos(dh_alpha[i + 1])*f[i + 1, 2] - sin(dh_alpha[i + 1])*f[i + 1, 3]);
    fc[i, 2] = st[i + 1]*f[i + 1, 1] + ct[i + 1]*(cos(dh_alpha[i + 1])*f[i + 1, 2] - sin(dh_alpha[i + 1])*f[i + 1, 3]);
    fc[i, 3] = sin(dh_alpha[i + 1])*f[i + 1, 2] + cos(dh_alpha[i + 1])*f[i + 1, 3];
    nc[i, 1] = ct[i + 1]*nm[i + 1, 1] - st[i + 1]*(cos(dh_alpha[i + 1])*nm[i + 1, 2] - sin(dh_alpha[i + 1])*nm[i + 1, 3]);
    nc[i, 2] = st[i + 1]*nm[i + 1, 1] + ct[i + 1]*(cos(dh_alpha[i + 1])*nm[i + 1, 2] - sin(dh_alpha[i + 1])*nm[i + 1, 3]);
    nc[i, 3] = sin(dh_alpha[i + 1])*nm[i + 1, 2] + cos(dh_alpha[i + 1])*nm[i + 1, 3];
  end for;
  for i in 1:n loop
    // f_i = fc_i + m ac_i (f_i: force link i-1 exerts on link i)
    f[i, 1] = fc[i, 1] + m[i]*ac[i, 1];
    f[i, 2] = fc[i, 2] + m[i]*ac[i, 2];
    f[i, 3] = fc[i, 3] + m[i]*ac[i, 3];
    // n_i = nc_i + p x fc_i + (p + rc) x (m ac_i) + I dw_i + w_i x (I w_i)
    nm[i, 1] = nc[i, 1]
      + dh_d[i]*sin(dh_alpha[i])*fc[i, 3] - dh_d[i]*cos(dh_alpha[i])*fc[i, 2]
      + m[i]*((dh_d[i]*sin(dh_alpha[i]) + rc[i, 2])*ac[i, 3] - (dh_d[i]*cos(dh_alpha[i]) + rc[i, 3])*ac[i, 2])
      + Ixx[i]*dw[i + 1, 1] + Ixy[i]*dw[i + 1, 2] + Ixz[i]*dw[i + 1, 3]
      + w[i + 1, 2]*(Ixz[i]*w[i + 1, 1] + Iyz[i]*w[i + 1, 2] + Izz[i]*w[i + 1, 3])
      - w[i + 1, 3]*(Ixy[i]*w[i + 1, 1] + Iyy[i]*w[i + 1, 2] + Iyz[i]*w[i + 1, 3]);
    nm[i, 2] = nc[i, 2]
      + dh_d[i]*cos(dh_alpha[i])*fc[i, 1] - dh_a[i]*fc[i, 3]
      + m[i]*((dh_d[i]*cos(dh_alpha[i]) + rc[i, 3])*ac[i, 1] - (dh_a[i] + rc[i, 1])*ac[i, 3])
      + Ixy[i]*dw[i + 1, 1] + Iyy[i]*dw[i + 1, 2] + Iyz[i]*dw[i + 1, 3]
      + w[i + 1, 3]*(Ixx[i]*w[i + 1, 1] + Ixy[i]*w[i + 1, 2] + Ixz[i]*w[i + 1, 3])
      - w[i + 1, 1]*(Ixz[i]*w[i + 1, 1] + Iyz[i]*w[i + 1, 2] + Izz[i]*w[i + 1, 3]);
    nm[i, 3] = nc[i, 3]
      + dh_a[i]*fc[i, 2] - dh_d[i]*sin(dh_alpha[i])*fc[i, 1]
      + m[i]*((dh_a[i] + rc[i, 1])*ac[i, 2] - (dh_d[i]*sin(dh_alpha[i]) + rc[i, 2])*ac[i, 1])
      + Ixz[i]*dw[i + 1, 1] + Iyz[i]*dw[i + 1, 2] + Izz[i]*dw[i + 1, 3]
      + w[i + 1, 1]*(Ixy[i]*w[i + 1, 1] + Iyy[i]*w[i + 1, 2] + Iyz[i]*w[i + 1, 3])
      - w[i + 1, 2]*(Ixx[i]*w[i + 1, 1] + Ixy[i]*w[i + 1, 2] + Ixz[i]*w[i + 1, 3]);
    // Joint torque: moment about z_{i-1} = (0, sin(alpha), cos(alpha)) in frame i
    tau[i] = sin(dh_alpha[i])*nm[i, 2] + cos(dh_alpha[i])*nm[i, 3];
    tau[i] + J_drive[i]*der(qd[i]) + b[i]*qd[i] = u[i] + tau_ext[i];
  end for;
  annotation(Documentation(info="<html>
<p>Generic rigid serial chain of <code>n</code> revolute joints described by a standard
Denavit-Hartenberg table: frame <i>i</i> is reached from frame <i>i-1</i> by
Rot<sub>z</sub>(q<sub>i</sub> + theta0<sub>i</sub>) Trans<sub>z</sub>(d<sub>i</sub>)
Trans<sub>x</sub>(a<sub>i</sub>) Rot<sub>x</sub>(alpha<sub>i</sub>); link <i>i</i> is rigidly
attached to frame <i>i</i>. Dynamics by the recursive Newton-Euler algorithm written as equations
(outward velocities and accelerations, inward forces and moments), all quantities of link
<i>i</i> expressed in frame <i>i</i>. The equations are linear in the joint accelerations
<code>der(qd)</code>; rehab-cosim's causalizer tears that block on <code>der(qd)</code>, whose
Jacobian is the mass matrix M(q).</p>
<p>Equation of motion: <code>(M(q) + diag(J_drive)) q'' + C(q,q') q' + G(q) + b q' = u + tau_ext</code>;
<code>J_drive</code> is the rotor inertia of each joint's motor reflected through its gear
(zero by default: the bare rigid-body chain).</p>
<p>The joint limits <code>q_min</code>, <code>q_max</code> are the ranges of the limit switches;
the model does not enforce them (the safety supervisor does).</p>
<p>An extending class gives the load at the tip: the rows <code>fc[n, :]</code> and
<code>nc[n, :]</code>, the force and moment (about origin n, in frame n) that the last link
exerts on its environment. <code>SerialChain</code> sets them to zero.</p>
</html>"));
end SerialChainBase;
