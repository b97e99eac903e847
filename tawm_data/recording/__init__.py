"""The recorder: tasks, physics stepping, policies, hold schedules, labels, frames, parallel jobs."""
