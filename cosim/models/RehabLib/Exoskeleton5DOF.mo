within RehabLib;
model Exoskeleton5DOF "5-DOF upper-limb rehabilitation exoskeleton (study A, Table 1 link data)"
  parameter Real m_link[5](each unit="kg") = {2.37123, 0.9926, 3.477, 0.618, 0.237} "Link masses m_i (Table 1)";
  parameter Real d_c[5](each unit="m") = {0.120, 0.145, 0.103, 0.032, 0.077} "Joint-to-centre-of-mass distances d_ci (Table 1)";
  parameter Real l[5](each unit="m") = {0.105, 0.290, 0.220, 0.057, 0.080} "Link lengths l_i (Table 1); l2 upper arm and l3 forearm are adjustable";
  parameter Real r_link[5](each unit="m") = {0.04, 0.04, 0.04, 0.03, 0.03} "Radius of the uniform cylinder modelling link i (assumed; not in the paper)";
  parameter Real b_joint[5](each unit="N.m.s/rad") = {0, 0, 0, 0, 0} "Joint viscous friction";
  parameter Real g0(unit="m/s2") = 9.81 "Magnitude of gravity (the base x axis points down)";
  extends SerialChain(
    n=5,
    dh_a={l[1], l[2], 0, 0, l[5]},
    dh_d={0, 0, 0, l[3] + l[4], 0},
    dh_alpha={-1.5707963267948966, 0, -1.5707963267948966, -1.5707963267948966, 0},
    dh_theta0={0, 0, 0, 1.5707963267948966, -1.5707963267948966},
    m=m_link,
    rc={{d_c[1] - l[1], 0, 0}, {d_c[2] - l[2], 0, 0}, {0, 0, d_c[3]}, {0, l[4] - d_c[4], 0}, {d_c[5] - l[5], 0, 0}},
    Ixx={m_link[1]*r_link[1]^2/2, m_link[2]*r_link[2]^2/2, m_link[3]*(3*r_link[3]^2 + l[3]^2)/12, m_link[4]*(3*r_link[4]^2 + l[4]^2)/12, m_link[5]*r_link[5]^2/2},
    Iyy={m_link[1]*(3*r_link[1]^2 + l[1]^2)/12, m_link[2]*(3*r_link[2]^2 + l[2]^2)/12, m_link[3]*(3*r_link[3]^2 + l[3]^2)/12, m_link[4]*r_link[4]^2/2, m_link[5]*(3*r_link[5]^2 + l[5]^2)/12},
    Izz={m_link[1]*(3*r_link[1]^2 + l[1]^2)/12, m_link[2]*(3*r_link[2]^2 + l[2]^2)/12, m_link[3]*r_link[3]^2/2, m_link[4]*(3*r_link[4]^2 + l[4]^2)/12, m_link[5]*(3*r_link[5]^2 + l[5]^2)/12},
    Ixy={0, 0, 0, 0, 0}, Ixz={0, 0, 0, 0, 0}, Iyz={0, 0, 0, 0, 0},
    b=b_joint,
    g={g0, 0, 0},
    q_min={-0.349, -0.698, -1.571, -1.396, -1.222},
    q_max={2.094, 2.618, 0.960, 1.484, 1.396});
  annotation(Documentation(info="<html>
<p>Right-arm exoskeleton of study A (SPEC.md, eq. 1, Table 1). Joints: 1 shoulder
abduction(+)/adduction, 2 shoulder flexion(+)/extension, 3 elbow flexion(+)/extension,
4 forearm supination(+)/pronation, 5 wrist flexion(+)/extension.</p>
<p>Base frame 0 at the shoulder abduction joint: x<sub>0</sub> down, y<sub>0</sub> lateral
(to the right), z<sub>0</sub> backward. Zero posture q = 0: upper arm hanging down, elbow
flexed 90 degrees with the forearm pointing forward, forearm neutral (thumb up, palm facing
medially), wrist straight.</p>
<table border=1>
<tr><th>i</th><th>joint</th><th>a<sub>i</sub></th><th>d<sub>i</sub></th><th>alpha<sub>i</sub></th><th>theta0<sub>i</sub></th></tr>
<tr><td>1</td><td>shoulder abduction</td><td>l1</td><td>0</td><td>-pi/2</td><td>0</td></tr>
<tr><td>2</td><td>shoulder flexion</td><td>l2</td><td>0</td><td>0</td><td>0</td></tr>
<tr><td>3</td><td>elbow flexion</td><td>0</td><td>0</td><td>-pi/2</td><td>0</td></tr>
<tr><td>4</td><td>forearm supination</td><td>0</td><td>l3 + l4</td><td>-pi/2</td><td>pi/2</td></tr>
<tr><td>5</td><td>wrist flexion</td><td>l5</td><td>0</td><td>0</td><td>-pi/2</td></tr>
</table>
<p>Links are uniform solid cylinders of length l<sub>i</sub> and radius r<sub>i</sub> along the
segment axis (x for links 1, 2, 5; z for link 3, the forearm up to the pronation joint; y for
link 4, the forearm from the pronation joint to the wrist). Each centre of mass lies on its
segment at d<sub>ci</sub> from the proximal joint, as Table 1 gives. Table 1 is not
self-consistent with uniform links (d<sub>c1</sub> = 120 mm exceeds l<sub>1</sub> = 105 mm, and
d<sub>c5</sub> = 77 mm is not l<sub>5</sub>/2 = 40 mm); the published d<sub>ci</sub> are kept.</p>
<p>A left arm is the mirror image: with mirrored joint sign conventions its joint-space
dynamics are identical, so one model serves both sides.</p>
</html>"));
end Exoskeleton5DOF;
