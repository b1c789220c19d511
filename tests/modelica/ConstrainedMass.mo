model ConstrainedMass "A mass on a spring whose position is prescribed: the force that holds it"
  parameter Real m(unit = "kg") = 2 "Mass";
  parameter Real k(unit = "N/m") = 50 "Spring stiffness";
  parameter Real A(unit = "m") = 0.1 "Amplitude of the prescribed motion";
  parameter Real omega(unit = "rad/s") = 3 "Frequency of the prescribed motion";
  Real x(unit = "m", start = 0) "Position";
  Real v(unit = "m/s", start = 0.3) "Velocity";
  output Real F(unit = "N") "Force that makes the mass follow x = A sin(omega t)";
equation
  der(x) = v;
  m*der(v) = F - k*x;
  x = A*sin(omega*time);
end ConstrainedMass;
