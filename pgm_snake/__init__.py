"""pgm_snake"""
