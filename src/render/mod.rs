//! The renderers, one method per module.
