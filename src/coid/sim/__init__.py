"""coid.sim"""
