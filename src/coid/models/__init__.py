"""coid.models"""
