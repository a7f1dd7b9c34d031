name: predictive_walk
description: >
  The predictive policy (foot loads at 200 Hz, knee and hip encoders at 1 kHz, the planner's step): stand
  1 s, then 4 steps at 100 steps/min with a short double support. Each swing knee is locked in terminal
  swing, when the encoders put the swing ankle at the step length (before the heel strike); the touchdown
  is confirmed by the load where and when the foot should land, and the trailing knee is freed at once.
  No scuff, no fault.
policy: predictive
config: {debounce: 0.01}
plan: {step_length: 0.5, step_duration: 0.6}
samples:
  - stand: {start: 0.0, duration: 1.0, load: 700, encoders: true}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left, encoders: true, double_support: 0.04}
expect:
  - {t: 0.0, within: 0.6, phase: double_support}
  - {t: 1.0, within: 0.05, left: unlocked, right: locked, phase: right_stance, until: 1.55}
  - {t: 1.5, within: 0.1, event: lock, leg: left}
  - {t: 1.6, within: 0.02, left: locked, right: unlocked, phase: left_stance, until: 2.15}
  - {t: 2.2, within: 0.02, left: unlocked, right: locked, phase: right_stance, until: 2.75}
  - {t: 2.8, within: 0.02, left: locked, right: unlocked, phase: left_stance}
  - {t: 1.0, until: 3.42, event: touchdown, count: 4}
  - {t: 0.5, until: 3.42, fault: any, count: 0}
  - {t: 0.0, until: 3.42, event: scuff_rejected, count: 0}
