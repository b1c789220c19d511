package Electromech "Connectors and components of a DC motor, written as in the MSL (simplified)"
  connector Pin
    Real v;
    flow Real i;
  end Pin;
  connector Flange
    Real phi;
    flow Real tau;
  end Flange;
  model Resistor
    parameter Real R = 1;
    Pin p, n;
  equation
    p.v - n.v = R*p.i;
    p.i + n.i = 0;
  end Resistor;
  model Inductor
    parameter Real L = 0.1;
    Pin p, n;
    Real i(start = 0, fixed = true);
  equation
    L*der(i) = p.v - n.v;
    p.i = i;
    p.i + n.i = 0;
  end Inductor;
  model Source
    parameter Real V = 10;
    Pin p, n;
  equation
    p.v - n.v = V;
    p.i + n.i = 0;
  end Source;
  model Ground
    Pin p;
  equation
    p.v = 0;
  end Ground;
  model EMF
    parameter Real k = 0.5;
    Pin p, n;
    Flange flange;
    Real w;
  equation
    p.i + n.i = 0;
    w = der(flange.phi);
    k*w = p.v - n.v;
    flange.tau = -k*p.i;
  end EMF;
  model Inertia
    parameter Real J = 0.01;
    Flange a, b;
    Real phi(start = 0, fixed = true);
    Real w(start = 0, fixed = true);
  equation
    phi = a.phi;
    phi = b.phi;
    der(phi) = w;
    J*der(w) = a.tau + b.tau;
  end Inertia;
  model DCMotor "A voltage source driving an inertia through a DC motor (R, L, EMF)"
    Source src; Resistor r; Inductor l; EMF emf; Inertia load; Ground g;
    output Real current "Motor current";
    output Real angle "Load angle";
    output Real speed "Load speed";
  equation
    current = l.i;
    angle = load.phi;
    speed = load.w;
    connect(src.p, r.p); connect(r.n, l.p); connect(l.n, emf.p); connect(emf.n, src.n);
    connect(src.n, g.p); connect(emf.flange, load.a);
  end DCMotor;
end Electromech;
