"""Trigger-bridge driver cores: protocol (frames), clock (ticks -> GPS time), imu (ADIS16488/HMC5883L), pipeline (link + processor)."""
