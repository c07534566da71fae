"""server: the FastAPI app, the trial manager and the viser 3-D scene (coming).

It composes vgc_core; vgc_core never imports it.
"""
