model LinearJoint "One joint: an inertia with viscous damping, driven by a torque"
  parameter Real J(unit="kg.m2") = 0.2 "Inertia";
  parameter Real c(unit="N.m.s/rad") = 0.5 "Viscous damping";
  input Real u(unit="N.m") "Torque";
  output Real q(start=0, fixed=true, unit="rad") "Angle";
  output Real qd(start=0, fixed=true, unit="rad/s") "Rate";
equation
  der(q) = qd;
  J*der(qd) = u - c*qd;
end LinearJoint;
