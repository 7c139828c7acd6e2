%YAML:1.0
---
stamp_lag_ms: 6.1905566344466216e+01
confidence: 9.9986223217769166e-01
frames: 135
stamp: arrival
