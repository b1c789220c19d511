within;
package RehabLib "Modelica models of rehabilitation robots and their patients (rehab-cosim)"
  annotation(Documentation(info="<html>
<p>Models compiled by rehab-cosim (pymoca front end, CasADi back end) into explicit ODEs and FMUs.
They keep to the Modelica subset documented in docs/modelica-subset.md.</p>
<p>Sign convention for interaction torques: <code>tau_ext</code> of an arm is the torque the
environment (the patient) exerts on the arm's joints, so that the arm obeys
<code>M(q) q'' + C(q,q') q' + G(q) + b q' = u + tau_ext</code>.</p>
</html>"));
end RehabLib;
