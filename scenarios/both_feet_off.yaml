name: both_feet_off
description: >
  Standing, then both feet read 0 N for 0.5 s from 2.0 s (the user is lifted, or both insoles
  fail low), then standing again. A walker has no flight phase: neither knee may unlock at any
  time; the stance-lifted-without-support sequence is an impossible_sequence fault once debounced
  (20 ms), and the flight fault follows at max_flight_time (0.1 s); recovery only 0.5 s after
  both feet are loaded again, into double support.
samples:
  - stand: {start: 0.0, duration: 2.0}
  - hold: {leg: left, start: 2.0, end: 2.5, load: 0}
  - hold: {leg: right, start: 2.0, end: 2.5, load: 0}
  - stand: {start: 2.5, duration: 1.5}
expect:
  - {t: 0.6, left: locked, right: locked, until: 4.0}
  - {t: 0.6, until: 4.0, event: unlock, count: 0}
  - {t: 2.0, within: 0.03, fault: impossible_sequence}
  - {t: 2.0, within: 0.11, fault: flight}
  - {t: 2.0, within: 0.03, phase: safe, until: 3.0}
  - {t: 2.5, within: 0.53, event: recovered}
  - {t: 2.5, until: 3.0, event: recovered, count: 0}
  - {t: 3.03, within: 0.02, phase: double_support, until: 4.0}
