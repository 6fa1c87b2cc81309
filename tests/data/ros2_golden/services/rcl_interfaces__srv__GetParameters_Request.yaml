names:
- flag
- gain
