model TwoLoops "A state driving a nonlinear algebraic loop of two unknowns"
  Real x(start = 1, fixed = true);
  Real z(start = 0.5);
  Real w(start = 0.5);
  output Real y;
equation
  der(x) = -z;
  z + sin(z) + w = x;
  w^3 + w = z;
  y = z;
end TwoLoops;
