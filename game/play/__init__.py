"""`shatter play`: the window (app), the player's actions, the key table (controls), the HUD and its overlay."""
