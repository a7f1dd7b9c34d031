name: walk_100
description: >
  Steady walking at 100 steps/min (step 0.6 s, double support 0.12 s), 6 steps from standing, insole
  noise +-10 N. Each swing knee unlocks within 30 ms of its foot's nominal liftoff and stays free
  until the nominal touchdown, locks within 20 ms of the touchdown, and both knees stay locked
  through every double support (entered within 80 ms: the load ramp to load_on plus the debounce);
  no fault, no scuff, exactly 6 touchdowns and 6 unlocks.
samples:
  - stand: {start: 0.0, duration: 1.0, noise: 10, seed: 11}
  - walk: {start: 1.0, cadence: 100, steps: 6, first: right, noise: 10, seed: 12}
  - stand: {start: 4.72, duration: 0.5, noise: 10, seed: 13}
expect:
  - {t: 0.6, within: 0.02, left: locked, right: locked, phase: double_support, until: 1.12}
  # step 0: right swings, nominal liftoff 1.12 s, touchdown 1.6 s
  - {t: 1.12, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 1.6}
  - {t: 1.6, within: 0.02, right: locked}
  - {t: 1.6, within: 0.08, left: locked, right: locked, phase: double_support, until: 1.72}
  # step 1: left swings, nominal liftoff 1.72 s, touchdown 2.2 s
  - {t: 1.72, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 2.2}
  - {t: 2.2, within: 0.02, left: locked}
  - {t: 2.2, within: 0.08, left: locked, right: locked, phase: double_support, until: 2.32}
  # step 2: right swings, nominal liftoff 2.32 s, touchdown 2.8 s
  - {t: 2.32, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 2.8}
  - {t: 2.8, within: 0.02, right: locked}
  - {t: 2.8, within: 0.08, left: locked, right: locked, phase: double_support, until: 2.92}
  # step 3: left swings, nominal liftoff 2.92 s, touchdown 3.4 s
  - {t: 2.92, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 3.4}
  - {t: 3.4, within: 0.02, left: locked}
  - {t: 3.4, within: 0.08, left: locked, right: locked, phase: double_support, until: 3.52}
  # step 4: right swings, nominal liftoff 3.52 s, touchdown 4 s
  - {t: 3.52, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 4}
  - {t: 4, within: 0.02, right: locked}
  - {t: 4, within: 0.08, left: locked, right: locked, phase: double_support, until: 4.12}
  # step 5: left swings, nominal liftoff 4.12 s, touchdown 4.6 s
  - {t: 4.12, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 4.6}
  - {t: 4.6, within: 0.02, left: locked}
  - {t: 4.6, within: 0.08, left: locked, right: locked, phase: double_support, until: 5.219}
  - {t: 0.6, until: 5.2, fault: any, count: 0}
  - {t: 0.6, until: 5.2, event: touchdown, count: 6}
  - {t: 0.6, until: 5.2, event: unlock, count: 6}
  - {t: 0.6, until: 5.2, event: scuff_rejected, count: 0}
