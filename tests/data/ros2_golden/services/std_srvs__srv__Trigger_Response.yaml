success: false
message: not now
