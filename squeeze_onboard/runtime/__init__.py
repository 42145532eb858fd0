"""The onboard application: asyncio runtime, MAVLink link, missions, failsafes (docs/APP.md)."""
