name: predictive_encoder_fault
description: >
  The predictive policy's walk with one encoder reading NaN (left knee) mid-swing at 1.3 s: a non_finite
  fault, both knees locked at once (fail-safe: the policy cannot place the swing foot without its
  encoders), held until the contact pattern has been consistent for recovery_time again (0.5 s).
policy: predictive
config: {debounce: 0.01}
plan: {step_length: 0.5, step_duration: 0.6}
samples:
  - stand: {start: 0.0, duration: 1.0, load: 700, encoders: true}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left, encoders: true, double_support: 0.04}
  - drop: {leg: encoders, start: 1.3, end: 1.301}
  - joints: {t: 1.3, left_knee: .nan}
expect:
  - {t: 1.1, left: unlocked, right: locked, phase: right_stance, until: 1.29}
  - {t: 1.3, within: 0.005, fault: non_finite}
  - {t: 1.3, within: 0.005, left: locked, right: locked, phase: safe, until: 1.5}
  - {t: 1.0, until: 1.29, fault: any, count: 0}
  - {t: 1.3, until: 1.79, event: unlock, count: 0}
  - {t: 1.3, within: 0.55, event: recovered}
