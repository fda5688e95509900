"""wnn subpackage."""
