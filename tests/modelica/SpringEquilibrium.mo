model SpringEquilibrium "A damped mass on a spring under a constant force, started at rest in equilibrium"
  parameter Real m(unit = "kg") = 1 "Mass";
  parameter Real k(unit = "N/m") = 4 "Stiffness";
  parameter Real c(unit = "N.s/m") = 0.5 "Damping";
  parameter Real F(unit = "N") = 2 "Constant force";
  output Real x(unit = "m", start = 0) "Position (start: the guess)";
  output Real v(unit = "m/s", start = 1) "Velocity (start: the guess)";
equation
  der(x) = v;
  m*der(v) = F - k*x - c*v;
initial equation
  der(x) = 0;
  der(v) = 0;
end SpringEquilibrium;
