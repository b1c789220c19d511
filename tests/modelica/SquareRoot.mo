model SquareRoot "y = sqrt(x) as the loop y*y = x: no real solution once x < 0"
  Real x(start = 2, fixed = true);
  output Real y(start = 1);
equation
  der(x) = -1;
  y*y = x;
end SquareRoot;
