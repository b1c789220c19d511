package Language "Models of the Modelica language features the front end takes, one feature each"
  record Spring "A record of parameters"
    parameter Real m = 1 "Mass";
    parameter Real k = 2 "Stiffness";
  end Spring;
  type Mode = enumeration(Off "No drive", On "Driven") "An enumeration";
  constant Real g = 9.81 "A package constant";
  function sq "A package-level function with an algorithm"
    input Real x;
    output Real y;
  algorithm
    y := x*x;
  end sq;
  model RecordParameters "der(x) = -k/m x with a record's modified parameters"
    parameter Spring s(m = 2);
    output Real x(start = 1, fixed = true);
  equation
    der(x) = -s.k/s.m*x;
  end RecordParameters;
  model EnumerationSwitch "der(x) = -x when the mode is On"
    parameter Mode mode = Mode.On;
    output Real x(start = 1, fixed = true);
  equation
    der(x) = if mode == Mode.On then -x else 0;
  end EnumerationSwitch;
  model PackageScope "A package constant and a package function: der(x) = -g x^2 / 10"
    output Real x(start = 1, fixed = true);
  equation
    der(x) = -g*sq(x)/10;
  end PackageScope;
  partial model Decay "A replaceable component"
    replaceable model Rate = Slow;
    Rate r;
    output Real x = r.x;
  end Decay;
  model Slow
    Real x(start = 1, fixed = true);
  equation
    der(x) = -x;
  end Slow;
  model Fast
    Real x(start = 1, fixed = true);
  equation
    der(x) = -3*x;
  end Fast;
  model Redeclared "extends Decay(redeclare model Rate = Fast): der(x) = -3 x"
    extends Decay(redeclare model Rate = Fast);
  end Redeclared;
  model MatrixOscillator "der(x) = A x, with min, max, size and sum of arrays"
    parameter Real A[2, 2] = [0, 1; -4, -0.2];
    Real x[2](start = {1, 0}, each fixed = true);
    output Real x1 = x[1];
    output Real spread = max(x) - min(x);
    output Real energy = sum(x .* x) + size(x, 1) - 2;
  equation
    der(x) = A*x;
  end MatrixOscillator;
  model Asserted "der(x) = -x, asserting x > 0.5: fails just after t = ln 2"
    output Real x(start = 1, fixed = true);
  equation
    der(x) = -x;
    assert(x > 0.5, "x fell below 0.5");
  end Asserted;
  model IfEquation "if x > 0 then der(x) = 1 else der(x) = 2, from x = -1: the switch at t = 0.5"
    output Real x(start = -1, fixed = true);
  equation
    if x > 0 then
      der(x) = 1;
    else
      der(x) = 2;
    end if;
  end IfEquation;
  model ImportedFunction "import of a package function: der(x) = -2 x"
    import Language.Tools.twice;
    output Real x(start = 1, fixed = true);
  equation
    der(x) = -twice(x);
  end ImportedFunction;
  package Tools
    function twice
      input Real a;
      output Real b;
    algorithm
      b := 2*a;
    end twice;
  end Tools;
end Language;
