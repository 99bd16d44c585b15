"""The front end: images to label images to polygon networks; and the renderer that makes images of networks."""
