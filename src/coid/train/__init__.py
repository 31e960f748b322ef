"""coid.train"""
