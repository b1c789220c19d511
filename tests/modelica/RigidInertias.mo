model RigidInertias "Two inertias on one rigid shaft, each with its own speed, driven by a torque"
  parameter Real J_a(unit = "kg.m2") = 0.01 "First inertia";
  parameter Real J_b(unit = "kg.m2") = 0.03 "Second inertia";
  parameter Real T(unit = "N.m") = 1 "Driving torque on the first inertia";
  Real phi_a(unit = "rad", start = 0, fixed = true) "Angle of the first inertia";
  Real phi_b(unit = "rad", start = 0) "Angle of the second inertia";
  output Real w_a(unit = "rad/s", start = 0, fixed = true) "Speed of the first inertia";
  output Real w_b(unit = "rad/s", start = 0) "Speed of the second inertia";
  Real tau(unit = "N.m") "Torque the shaft passes from the first inertia to the second";
equation
  der(phi_a) = w_a;
  der(phi_b) = w_b;
  J_a*der(w_a) = T - tau;
  J_b*der(w_b) = tau;
  phi_a = phi_b;
end RigidInertias;
