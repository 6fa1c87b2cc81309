results:
- successful: true
  reason: ''
- successful: false
  reason: read-only
