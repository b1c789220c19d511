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
  model RLCircuit "der(L*i) = V - R*i with the inductance a parameter (it compiled as L*der(i) + L*i)"
    parameter Real L = 0.5;
    parameter Real R = 2;
    parameter Real V = 4;
    output Real i(start = 0, fixed = true);
  equation
    der(L*i) = V - R*i;
  end RLCircuit;
  model ForChain "A chain of first-order lags written with a for-equation and x[end]"
    parameter Integer n = 4;
    Real x[n](start = {1, 0, 0, 0}, each fixed = true);
    output Real last = x[end];
  equation
    der(x[1]) = -x[1];
    for k in 2:n loop
      der(x[k]) = x[k - 1] - x[k];
    end for;
  end ForChain;
  model AlgorithmSection "An algorithm with if: y := -x; if x < 0.5 then y := -0.5*x; der(x) = y"
    output Real x(start = 1, fixed = true);
    Real y;
  algorithm
    y := -x;
    if x < 0.5 then
      y := -0.5*x;
    end if;
  equation
    der(x) = y;
  end AlgorithmSection;
  function horner "1 + 2 v + 3 v^2 by Horner's rule, a loop in a function"
    input Real v;
    output Real p;
  protected
    Real c[3] = {3, 2, 1};
  algorithm
    p := 0;
    for k in 1:3 loop
      p := p*v + c[k];
    end for;
  end horner;
  model FunctionLoop "der(x) = -horner(x) / 10"
    output Real x(start = 1, fixed = true);
  equation
    der(x) = -horner(x)/10;
  end FunctionLoop;
  model MatrixImplicit "M der(v) = -v with M = [2, 0.5; 0.5, 1] written as a matrix literal"
    Real M[2, 2];
    Real v[2](start = {1, -1}, each fixed = true);
    output Real v1 = v[1];
    output Real v2 = v[2];
  equation
    M = [2, 0.5; 0.5, 1];
    M*der(v) = -v;
  end MatrixImplicit;
  model InitialValue "initial equation x = 2*a: the start follows the parameter"
    parameter Real a = 1.5;
    output Real x;
  initial equation
    x = 2*a;
  equation
    der(x) = -x;
  end InitialValue;
  model CalculatedParameter "parameter b = 2*a: der(x) = -b x"
    parameter Real a = 0.75;
    parameter Real b = 2*a;
    output Real x(start = 1, fixed = true);
  equation
    der(x) = -b*x;
  end CalculatedParameter;
  model LagBase "der(x) = k (u0 - x)"
    parameter Real k = 1;
    parameter Real u0 = 1;
    output Real x(start = 0, fixed = true);
  equation
    der(x) = k*(u0 - x);
  end LagBase;
  model ExtendsModified "extends LagBase(k = 3, u0 = 2)"
    extends LagBase(k = 3, u0 = 2);
  end ExtendsModified;
  model CrossProduct "der(w) = cross(a, w): a rotation about a"
    parameter Real a[3] = {0, 0, 2};
    Real w[3](start = {1, 0, 0}, each fixed = true);
    output Real w1 = w[1];
    output Real w2 = w[2];
  equation
    der(w) = cross(a, w);
  end CrossProduct;
  model TimeDriven "der(x) = sin(time) - x"
    output Real x(start = 0, fixed = true);
  equation
    der(x) = sin(time) - x;
  end TimeDriven;
  model CoulombDrive "m der(v) = F - F_c noEvent(sign(v)): a drive beating the friction"
    parameter Real m = 1;
    parameter Real F = 1;
    parameter Real F_c = 0.4;
    output Real v(start = 0.1, fixed = true);
  equation
    m*der(v) = F - F_c*noEvent(sign(v));
  end CoulombDrive;
  model MinimalArm "A pendulum in its angle: m l^2 der(w) = -m g l sin(q) - b w"
    parameter Real m = 1;
    parameter Real l = 0.5;
    parameter Real b = 0.1;
    output Real q(start = 1, fixed = true);
    Real w(start = 0, fixed = true);
  equation
    der(q) = w;
    m*l^2*der(w) = -m*9.81*l*sin(q) - b*w;
  end MinimalArm;
  function polar "Two outputs: the radius and angle of (x, y)"
    input Real x;
    input Real y;
    output Real r;
    output Real phi;
  algorithm
    r := sqrt(x^2 + y^2);
    phi := atan2(y, x);
  end polar;
  model MultipleOutputs "(r, phi) = polar(x, 1); der(x) = phi - r"
    output Real x(start = 1, fixed = true);
    Real r;
    Real phi;
  equation
    (r, phi) = polar(x, 1);
    der(x) = phi - r;
  end MultipleOutputs;
  model ForRelations "A relation inside a for-equation: one event per element"
    parameter Integer n = 3;
    Real x[n](start = {1, 0.8, 0.6}, each fixed = true);
    output Real x1 = x[1];
    output Real x3 = x[3];
  equation
    for i in 1:n loop
      der(x[i]) = if x[i] > 0.5 then -x[i] else -0.5*x[i];
    end for;
  end ForRelations;
end Language;
