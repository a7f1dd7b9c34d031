name: walk_80
description: >
  Steady walking at 80 steps/min (slow; step 0.75 s, double support 0.15 s), 4 steps from standing,
  insole noise +-10 N. Each swing knee unlocks within 30 ms of its foot's nominal liftoff and stays
  free until the nominal touchdown, locks within 20 ms of the touchdown, and both knees stay locked
  through every double support (entered within 80 ms: the load ramp to load_on plus the debounce);
  no fault, no scuff, exactly 4 touchdowns and 4 unlocks.
samples:
  - stand: {start: 0.0, duration: 1.0, noise: 10, seed: 1}
  - walk: {start: 1.0, cadence: 80, steps: 4, first: left, noise: 10, seed: 2}
  - stand: {start: 4.15, duration: 0.5, noise: 10, seed: 3}
expect:
  - {t: 0.6, within: 0.02, left: locked, right: locked, phase: double_support, until: 1.15}
  # step 0: left swings, nominal liftoff 1.15 s, touchdown 1.75 s
  - {t: 1.15, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 1.75}
  - {t: 1.75, within: 0.02, left: locked}
  - {t: 1.75, within: 0.08, left: locked, right: locked, phase: double_support, until: 1.9}
  # step 1: right swings, nominal liftoff 1.9 s, touchdown 2.5 s
  - {t: 1.9, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 2.5}
  - {t: 2.5, within: 0.02, right: locked}
  - {t: 2.5, within: 0.08, left: locked, right: locked, phase: double_support, until: 2.65}
  # step 2: left swings, nominal liftoff 2.65 s, touchdown 3.25 s
  - {t: 2.65, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 3.25}
  - {t: 3.25, within: 0.02, left: locked}
  - {t: 3.25, within: 0.08, left: locked, right: locked, phase: double_support, until: 3.4}
  # step 3: right swings, nominal liftoff 3.4 s, touchdown 4 s
  - {t: 3.4, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 4}
  - {t: 4, within: 0.02, right: locked}
  - {t: 4, within: 0.08, left: locked, right: locked, phase: double_support, until: 4.64}
  - {t: 0.6, until: 4.65, fault: any, count: 0}
  - {t: 0.6, until: 4.65, event: touchdown, count: 4}
  - {t: 0.6, until: 4.65, event: unlock, count: 4}
  - {t: 0.6, until: 4.65, event: scuff_rejected, count: 0}
