name: nan_message
description: >
  Walking at 100 steps/min with two non-finite load messages: a NaN from the left (stance) foot at
  1.9025 s and a +inf from the right (swing) foot at 3.1025 s. Each one locks both knees at once
  (fail-safe, non_finite fault naming the foot, counted twice in all: the first is cleared by
  recovery); the logic recovers recovery_time (0.5 s) after that foot's contact is debounced
  again, into the phase the feet show then (right stance with the left knee free after the
  first, double support after the second).
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left}
  - stand: {start: 3.52, duration: 0.5}
  - {t: 1.9025, leg: left, load: .nan}
  - {t: 3.1025, leg: right, load: .inf}
expect:
  - {t: 1.9025, within: 0.01, fault: non_finite, leg: left}
  - {t: 1.9025, within: 0.01, left: locked, right: locked, phase: safe, until: 2.42}
  - {t: 1.925, within: 0.51, event: recovered}
  - {t: 2.43, within: 0.01, left: unlocked, right: locked, phase: right_stance, until: 2.8}
  - {t: 3.1025, within: 0.01, fault: non_finite, leg: right}
  - {t: 3.1025, within: 0.01, left: locked, right: locked, phase: safe, until: 3.62}
  - {t: 3.63, within: 0.01, left: locked, right: locked, phase: double_support, until: 4.0}
  - {t: 0.6, until: 4.0, fault: non_finite, count: 2}
  - {t: 0.6, until: 4.0, fault: any, count: 2}
