within RehabLib;
model VirtualPatient "Virtual patient holding the WAM's end effector (study B): intended reaching, limb impedance, strength, fatigue, motor noise"
  parameter Real x_A[3](each unit="m") = {0.45, -0.15, 0.25} "First target of the reach, base frame";
  parameter Real x_B[3](each unit="m") = {0.45, 0.15, 0.25} "Second target of the reach, base frame";
  parameter Real T_move(unit="s") = 1.5 "Duration of one reach (set per section by the study from strength and resistance)";
  parameter Real T_pause(unit="s") = 0.5 "Pause at each target";
  parameter Real K_rest(unit="N/m") = 100 "Endpoint stiffness of the relaxed arm (100-300 N/m: Mussa-Ivaldi et al. 1985, Perreault et al. 2001)";
  parameter Real K_active(unit="N/m") = 600 "Endpoint stiffness added at full activation (up to about 1000 N/m: Perreault et al. 2001)";
  parameter Real B_rest(unit="N.s/m") = 5 "Endpoint damping of the relaxed arm (5-20 N s/m: Tsuji et al. 1995)";
  parameter Real B_active(unit="N.s/m") = 25 "Endpoint damping added at full activation (Tsuji et al. 1995)";
  parameter Real F_max(unit="N") = 40 "Strength capacity: the largest force the patient can produce";
  parameter Real F_anticipated(unit="N") = 0 "Resistance the patient has learnt to expect: feedforward force along the intended motion (internal model: Shadmehr and Mussa-Ivaldi 1994)";
  parameter Real v_ff(unit="m/s") = 0.01 "Intended speed over which the feedforward fades in";
  parameter Real tau_act(unit="s") = 0.05 "Activation time constant (excitation to activation, 30-60 ms)";
  parameter Real fatigue_rate(unit="1/s") = 0.01 "Fatigue build-up rate at full effort";
  parameter Real recovery_rate(unit="1/s") = 0.002 "Fatigue recovery rate";
  parameter Real quality(unit="1") = 0.5 "Movement quality: 1 smooth, 0 jerky";
  parameter Real noise_gain(unit="1") = 0.3 "Standard deviation of the force noise per unit force at quality 0 (signal-dependent noise: Harris and Wolpert 1998)";
  parameter Real noise_freq[4](each unit="rad/s") = {7.3, 13.1, 21.7, 33.9} "Frequencies of the deterministic pseudo-noise";
  parameter Real noise_phase[4](each unit="rad") = {0.3, 1.9, 4.1, 5.6} "Phases of the pseudo-noise (its seed)";
  input Real x[3](each unit="m") "End-effector position, base frame";
  input Real v[3](each unit="m/s") "End-effector velocity, base frame";
  output Real F[3](each unit="N") "Force the hand exerts on the end effector (what the force sensor reads)";
  Real activation(start=0, fixed=true, unit="1") "Muscle activation";
  Real fatigue(start=0, fixed=true, unit="1") "Fatigue: the fraction of the strength not available";
  Real phase(unit="s") "Time within the current back-and-forth cycle";
  Real tau(unit="1") "Progress of the current reach, 0 at A, 1 at B";
  Real tau_rate(unit="1/s") "Rate of tau";
  Real s(unit="1") "Minimum-jerk position profile of tau (Flash and Hogan 1985)";
  Real s_rate(unit="1/s") "Rate of s";
  Real x_int[3](each unit="m") "Intended hand position";
  Real v_int[3](each unit="m/s") "Intended hand velocity";
  Real F_ff[3](each unit="N") "Feedforward force against the expected resistance";
  Real F_demand[3](each unit="N") "Force the patient asks of the muscles: feedforward plus impedance";
  Real demand(unit="N") "Magnitude of the demanded force";
  Real effort(unit="N") "Magnitude of the demanded force with motor noise";
  Real F_avail(unit="N") "Force available: the strength less fatigue";
  Real limit(unit="1") "Scaling of the demand to what is available";
  Real noise(unit="1") "Relative force noise";
equation
  phase = time - floor(time/(2*(T_move + T_pause)))*2*(T_move + T_pause);
  tau = if noEvent(phase < T_move + T_pause) then min(phase/T_move, 1) else max(1 - (phase - T_move - T_pause)/T_move, 0);
  tau_rate = if noEvent(phase < T_move) then 1/T_move else (if noEvent(phase < T_move + T_pause) then 0 else (if noEvent(phase < 2*T_move + T_pause) then -1/T_move else 0));
  s = 10*tau^3 - 15*tau^4 + 6*tau^5;
  s_rate = (30*tau^2 - 60*tau^3 + 30*tau^4)*tau_rate;
  for k in 1:3 loop
    x_int[k] = x_A[k] + (x_B[k] - x_A[k])*s;
    v_int[k] = (x_B[k] - x_A[k])*s_rate;
    F_ff[k] = F_anticipated*v_int[k]/sqrt(v_int[1]^2 + v_int[2]^2 + v_int[3]^2 + v_ff^2);
    F_demand[k] = F_ff[k] + (K_rest + K_active*activation)*(x_int[k] - x[k]) + (B_rest + B_active*activation)*(v_int[k] - v[k]);
    F[k] = F_demand[k]*(1 + noise)*limit;
  end for;
  demand = sqrt(F_demand[1]^2 + F_demand[2]^2 + F_demand[3]^2);
  F_avail = F_max*(1 - fatigue);
  effort = demand*(1 + noise);
  limit = min(1, F_avail/max(effort, 1e-9));
  noise = noise_gain*(1 - quality)*(sin(noise_freq[1]*time + noise_phase[1]) + sin(noise_freq[2]*time + noise_phase[2])
    + sin(noise_freq[3]*time + noise_phase[3]) + sin(noise_freq[4]*time + noise_phase[4]))/sqrt(2);
  tau_act*der(activation) = min(1, demand/F_max) - activation;
  der(fatigue) = fatigue_rate*(effort*limit/F_max)*(1 - fatigue) - recovery_rate*fatigue;
  annotation(Documentation(info="<html>
<p>The patient of study B holds the WAM's end effector through the force sensor and reaches
back and forth between targets A and B. The intended hand path is a minimum-jerk profile
(Flash and Hogan 1985) of duration T_move with a pause T_pause at each target. The force
is a learnt feedforward against the expected resistance (an internal model of the load,
Shadmehr and Mussa-Ivaldi 1994) plus an endpoint impedance about the intended motion,
<code>F = F_ff + K (x_int - x) + B (v_int - v)</code>, whose stiffness and damping rise with
the muscle activation (Perreault et al. 2001; Tsuji et al. 1995). Without the feedforward a
stronger patient (lower activation, so lower stiffness) would lag further behind the
intended path under the same load. Activation follows the
normalised effort with a first-order lag. The force cannot exceed the strength capacity
less fatigue, <code>F_max (1 - fatigue)</code>; fatigue builds up with the force produced and
recovers slowly. Motor noise is signal-dependent (Harris and Wolpert 1998): a relative
perturbation of standard deviation <code>noise_gain (1 - quality)</code>, made of four
sinusoids so that the FMU stays deterministic; the strength limit applies to the noisy
force, so the hand never pushes harder than the available strength. All parameters are FMU parameters so that a
study can set a patient up and change it between sessions.</p>
</html>"));
end VirtualPatient;
