"""Hobby sensor boards on a serial line: text lines or checksummed binary frames."""
