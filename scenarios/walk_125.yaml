name: walk_125
description: >
  Steady walking at 125 steps/min (fast; step 0.48 s, double support 96 ms), 6 steps from standing,
  insole noise +-10 N. Each swing knee unlocks within 30 ms of its foot's nominal liftoff and stays
  free until the nominal touchdown, locks within 20 ms of the touchdown, and both knees stay locked
  through every double support (entered within 80 ms: the load ramp to load_on plus the debounce);
  no fault, no scuff, exactly 6 touchdowns and 6 unlocks.
samples:
  - stand: {start: 0.0, duration: 1.0, noise: 10, seed: 21}
  - walk: {start: 1.0, cadence: 125, steps: 6, first: left, noise: 10, seed: 22}
  - stand: {start: 3.98, duration: 0.5, noise: 10, seed: 23}
expect:
  - {t: 0.6, within: 0.02, left: locked, right: locked, phase: double_support, until: 1.096}
  # step 0: left swings, nominal liftoff 1.096 s, touchdown 1.48 s
  - {t: 1.096, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 1.48}
  - {t: 1.48, within: 0.02, left: locked}
  - {t: 1.48, within: 0.08, left: locked, right: locked, phase: double_support, until: 1.576}
  # step 1: right swings, nominal liftoff 1.576 s, touchdown 1.96 s
  - {t: 1.576, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 1.96}
  - {t: 1.96, within: 0.02, right: locked}
  - {t: 1.96, within: 0.08, left: locked, right: locked, phase: double_support, until: 2.056}
  # step 2: left swings, nominal liftoff 2.056 s, touchdown 2.44 s
  - {t: 2.056, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 2.44}
  - {t: 2.44, within: 0.02, left: locked}
  - {t: 2.44, within: 0.08, left: locked, right: locked, phase: double_support, until: 2.536}
  # step 3: right swings, nominal liftoff 2.536 s, touchdown 2.92 s
  - {t: 2.536, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 2.92}
  - {t: 2.92, within: 0.02, right: locked}
  - {t: 2.92, within: 0.08, left: locked, right: locked, phase: double_support, until: 3.016}
  # step 4: left swings, nominal liftoff 3.016 s, touchdown 3.4 s
  - {t: 3.016, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 3.4}
  - {t: 3.4, within: 0.02, left: locked}
  - {t: 3.4, within: 0.08, left: locked, right: locked, phase: double_support, until: 3.496}
  # step 5: right swings, nominal liftoff 3.496 s, touchdown 3.88 s
  - {t: 3.496, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 3.88}
  - {t: 3.88, within: 0.02, right: locked}
  - {t: 3.88, within: 0.08, left: locked, right: locked, phase: double_support, until: 4.475}
  - {t: 0.6, until: 4.47, fault: any, count: 0}
  - {t: 0.6, until: 4.47, event: touchdown, count: 6}
  - {t: 0.6, until: 4.47, event: unlock, count: 6}
  - {t: 0.6, until: 4.47, event: scuff_rejected, count: 0}
