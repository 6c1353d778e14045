"""mfacjax."""
