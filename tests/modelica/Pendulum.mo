model Pendulum "A pendulum in Cartesian coordinates: a point mass on a massless rod (index 3)"
  parameter Real L(unit = "m") = 1 "Rod length";
  parameter Real m(unit = "kg") = 1 "Mass";
  parameter Real g(unit = "m/s2") = 9.81 "Gravity";
  output Real x(unit = "m", start = 0.479425538604203, fixed = true) "Horizontal position (L sin 0.5)";
  output Real y(unit = "m", start = -0.8775825618903728) "Vertical position";
  Real vx(unit = "m/s", start = 0, fixed = true) "Horizontal velocity";
  Real vy(unit = "m/s", start = 0) "Vertical velocity";
  Real F(unit = "N", start = 9) "Rod force";
equation
  der(x) = vx;
  der(y) = vy;
  m*der(vx) = -F*x/L;
  m*der(vy) = -F*y/L - m*g;
  x^2 + y^2 = L^2;
end Pendulum;
