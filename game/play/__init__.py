"""`shatter play`: the interactive window (app), its input mapping (controls) and on-screen overlay."""
