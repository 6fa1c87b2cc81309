success: true
message: armed
