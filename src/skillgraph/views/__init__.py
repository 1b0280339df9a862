"""Views of recorded runs: the MP4 video and GIF of a bag's camera, and the report page."""
