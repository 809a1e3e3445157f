/*
 * TripleStepControllerC: the triple-step controller of Gao et al. 2014 in C, the twin of the Python
 * TripleStepController FMU (clutch_fmu/control/triple_step.py behind python_fmus/controller_slave.py):
 * the same variables, SI units, causalities and start values (the interface is the Python one,
 * `triple_step_variables`), the same law and sampling rule.
 *
 * Design (one C function per block of the law, as the Python modules split it):
 *
 *   adc_quantize()      adc.py: q(x) = lo + lsb clamp(round_half_even((x - lo)/lsb), 0, 2^bits - 1)
 *   model_*()           model.py, eq. (7)-(10): B = b2 b3, A1 = da2/dx1 (35), A2 = da2/dx2 (38),
 *                       fs (10), the model acceleration x2' (5b) with Coulomb sign(x2)
 *   law_terms()         law.py, (31)-(33) (`full`) or (39)-(40) as printed: fs + ff + fP e1 + fI chi
 *                       + fD e1' (+ fDD e1''); coefficients (33)
 *   back_calculation()  law.py: chi <- chi + Ts (e1 + (sat(u) - u) / (fI Tt)), forward Euler
 *   shaping_update()    shaping.py, (34): exact-ZOH 2nd-order filter in error coordinates, flush < TINY
 *   setpoint_update()   setpoint.py: jumps through p^4/(s+p)^4 (exact ZOH, deviation coordinates),
 *                       the smooth part passed through with backward differences
 *   observer_correct()  observer.py: x_hat = x_prior + K (z - C x_prior), z = (q(x1), q(x3))
 *   observer_predict()  observer.py: `substeps` explicit substeps of the nonlinear model, current
 *                       linearly implicit, stick/slip at zero speed, d a random walk
 *   observer_gain()     observer.py: K of the linear model at linearization_position, discretized by
 *                       expm (scaling and squaring, Taylor), from the discrete Riccati equation solved
 *                       by the Riccati recursion iterated to its fixed point (quadratic convergence is
 *                       not needed: 4x4, once at setup); checked against scipy's solve_discrete_are.
 *
 * State (struct CfmuModel, plain data so FMU state get/set is a byte copy): chi, the last unsaturated
 * u and speed, the observer state (x1, x2, x3, d) and the set-point generator (r_(k-1), w0..w3, S', S'')
 * for the default variant; the two shaping filters (y, y') for paper/full/filtered; the held duty,
 * the sample grid's start time and the sample_due flag; the derived data of setup (K, the filters'
 * transition matrices, the model constants, the spring contact point).
 *
 * Sampling (controller_slave.py): samples at t0 + k sample_time, u held in between (1 ms ZOH). A
 * communication step may not span a sample instant (fmi2Error, the Python message). The pending sample
 * is computed by cfmu_model_outputs from the state and the inputs as they are, and committed by the
 * next fmi2DoStep (as PIDControllerC; the Python slave latches it at the first fmi2GetReal in step mode
 * instead: both give the same u when a master sets the inputs, then reads or steps).
 *
 * Variants (`variant`): 0 default = full law on the observer's estimates with the set-point generator;
 * 1 paper = (39)-(40) on the shaping filter's outputs of reference and measured position, fs, A1, A2 at
 * (y, y', measured current); 2 full = (31)-(32) with the same filters; 3 filtered = paper with its own
 * gains (omega_n 900). TODO (next session): the variants' gain presets for the gains a host did not set
 * (needs cfmu to tell which parameters were set), and the seeded sensor noise (numpy's PCG64 and its
 * ziggurat standard_normal, to be reproduced bit for bit).
 */
