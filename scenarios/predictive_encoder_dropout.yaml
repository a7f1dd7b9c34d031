name: predictive_encoder_dropout
description: >
  The predictive policy's walk with the encoders silent from 1.2 s to 1.5 s mid-swing while the insoles
  go on: once no encoder reading came for stale_timeout (50 ms) the encoders are stale, both knees are
  locked, and they stay locked until the encoders are back and the contact pattern has been consistent
  for recovery_time (0.5 s).
policy: predictive
config: {debounce: 0.01}
plan: {step_length: 0.5, step_duration: 0.6}
samples:
  - stand: {start: 0.0, duration: 1.0, load: 700, encoders: true}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left, encoders: true, double_support: 0.04}
  - drop: {leg: encoders, start: 1.2, end: 1.5}
expect:
  - {t: 1.1, left: unlocked, right: locked, phase: right_stance, until: 1.2}
  - {t: 1.2, within: 0.06, fault: stale}
  - {t: 1.2, within: 0.06, left: locked, right: locked, phase: safe, until: 1.5}
  - {t: 1.0, until: 1.2, fault: any, count: 0}
  - {t: 1.25, until: 1.99, event: unlock, count: 0}
  - {t: 1.5, within: 0.55, event: recovered}
