name: long_double_stance
description: >
  Walking at 100 steps/min, a 3 s pause in double support with the weight shifted between the
  feet (80/20, 20/80, 50/50: the lighter foot still carries 140 N, above load_on), then walking
  again. Both knees stay locked through the whole pause with no fault (a long double stance is
  normal), and the next step starts normally: the left swing knee unlocks after its liftoff.
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 2, first: left, noise: 10, seed: 5}
  - stand: {start: 2.32, duration: 1.0, split: 0.8, noise: 10, seed: 6}
  - stand: {start: 3.32, duration: 1.0, split: 0.2, noise: 10, seed: 7}
  - stand: {start: 4.32, duration: 1.0, split: 0.5, noise: 10, seed: 8}
  - walk: {start: 5.32, cadence: 100, steps: 2, first: left, noise: 10, seed: 9}
  - stand: {start: 6.64, duration: 0.5}
expect:
  - {t: 1.72, within: 0.03, right: unlocked, phase: left_stance, until: 2.2}
  - {t: 2.2, within: 0.02, right: locked}
  - {t: 2.2, within: 0.08, left: locked, right: locked, phase: double_support, until: 5.44}
  - {t: 2.25, until: 5.44, event: liftoff, count: 0}
  - {t: 2.25, until: 5.44, event: unlock, count: 0}
  - {t: 5.44, within: 0.03, left: unlocked, right: locked, phase: right_stance, until: 5.92}
  - {t: 5.92, within: 0.02, left: locked}
  - {t: 6.04, within: 0.03, right: unlocked, left: locked, phase: left_stance, until: 6.52}
  - {t: 6.52, within: 0.08, left: locked, right: locked, phase: double_support, until: 7.1}
  - {t: 0.6, until: 7.1, fault: any, count: 0}
  - {t: 0.6, until: 7.1, event: touchdown, count: 4}
