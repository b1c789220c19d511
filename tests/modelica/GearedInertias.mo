model GearedInertias "A motor inertia driving a load inertia through an ideal gear of ratio n"
  parameter Real J_m(unit = "kg.m2") = 0.001 "Motor inertia";
  parameter Real J_l(unit = "kg.m2") = 0.5 "Load inertia";
  parameter Real n = 20 "Gear ratio: motor angle / load angle";
  parameter Real T(unit = "N.m") = 0.1 "Motor torque";
  Real phi_m(unit = "rad", start = 0, fixed = true) "Motor angle";
  Real w_m(unit = "rad/s", start = 0, fixed = true) "Motor speed";
  output Real phi_l(unit = "rad", start = 0) "Load angle";
  output Real w_l(unit = "rad/s", start = 0) "Load speed";
  Real tau_m(unit = "N.m") "Torque the gear takes from the motor";
  Real tau_l(unit = "N.m") "Torque the gear gives the load";
equation
  der(phi_m) = w_m;
  J_m*der(w_m) = T - tau_m;
  der(phi_l) = w_l;
  J_l*der(w_l) = tau_l;
  phi_m = n*phi_l;
  tau_l = n*tau_m;
end GearedInertias;
